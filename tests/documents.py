"""Helpers for tests that feed broken JSON documents to a reader."""

from __future__ import annotations

import copy


def broken(doc, path, value):
    """A deep copy of ``doc`` with the entry at ``path`` (keys / indices) set to ``value``, or deleted
    when ``value`` is ``KeyError``."""
    doc = copy.deepcopy(doc)
    node = doc
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc
