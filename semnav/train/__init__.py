"""Training loops for PointNet and NaVAE (`semnav train`)."""
