"""Shared test set-up: puts this directory on sys.path for the helper modules."""
