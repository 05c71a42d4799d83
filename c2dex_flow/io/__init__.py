"""Importers and exporters of upstream tools' real on-disk formats; each validates what it reads."""
