"""Helpers called by the toy tasks (edited by the tests to check code fingerprints)."""


def double(x):
    return x * 2.0
