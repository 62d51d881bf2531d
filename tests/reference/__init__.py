"""The readable numpy reference of the model, which the compiled path is held against (tests only)."""
