"""cbnirl.inference.sampler."""
