"""The AR view: what the surgeon sees on the laparoscope video."""

from radioguide.ar.overlay import ArStyle, draw_ar

__all__ = ["ArStyle", "draw_ar"]
