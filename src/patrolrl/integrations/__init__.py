"""Adapters to other libraries, one module each (Stable-Baselines3: :mod:`.sb3`)."""
