"""Image similarity, below split and curate (both import it; it imports neither): perceptual hashes (phash), the
multi-index Hamming search (search), the geometric check of candidate pairs (verify), exact / near duplicates and
their label conflicts (duplicates), the links and groups they make (groups), and planted copies to measure recall
(plant)."""
