"""Configuration records: the drive and the grains (SI <-> dimensionless)."""
