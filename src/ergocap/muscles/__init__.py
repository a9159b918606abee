"""Muscle activity without AnyBody (thesis 3.2-3.3): static optimisation on an open model, %MVC into OCRA."""
