"""The model-gap workflow: find where model and flight disagree, name the missing effect, add it."""
