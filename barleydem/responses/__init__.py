"""Reducers from engine outputs to the responses of each virtual test."""
