"""What a camera sees of a drone, shared below synth, curate and deploy: pinhole camera profiles (camera) and the
class table of physical widths (classes). Synthetic rendering projects through them, ranging inverts them, data
cards print the widths."""
