"""The steps of the method, one module per step, each a family of swappable stages."""
