"""The configs, importable as the package layervec.conf (Hydra: pkg://layervec.conf) once installed."""
