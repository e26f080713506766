"""semnav."""
