"""Local planning and command safety: DWA, pure pursuit, the obstacle map they share, the safety gate."""
