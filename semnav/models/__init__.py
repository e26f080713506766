"""NaVAE and its PointNet (Sec. III-A): networks, losses, heatmap, checkpoints, inference."""
