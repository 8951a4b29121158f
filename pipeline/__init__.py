"""A small engine for declarative, cached DAGs of stages. It knows nothing about images."""
from pipeline.errors import UserError, check_flag, check_seed
from pipeline.stage import Stage

__all__ = ["Stage", "UserError", "check_flag", "check_seed"]
