"""Suite-wide settings: hypothesis without deadlines (first calls compile with Numba; CI machines are busy)."""

from hypothesis import HealthCheck, settings

settings.register_profile(
    "project", deadline=None, max_examples=100, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
settings.load_profile("project")
