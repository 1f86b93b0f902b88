"""Golden vectors: ``valid.json`` and ``invalid.json``, made by ``python -m protocol.vectors.make``."""
