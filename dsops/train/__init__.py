"""Training: task-aligned assignment, YOLOv8/11 loss, the trainer loop, EMA, checkpoints, DDP."""
