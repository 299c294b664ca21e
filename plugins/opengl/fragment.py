"""`mode: fragment` of the `opengl` backend (placeholder while it is built)."""

from .backend import OpenGLBackend


class FragmentMode(OpenGLBackend):
    """The paper's fragment pipeline."""
