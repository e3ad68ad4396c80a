"""Package data: the shipped benchmark suites (``quadadapt benchmark`` runs ``standard`` by default)."""
