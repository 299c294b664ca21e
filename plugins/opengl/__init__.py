"""The OpenGL backend (`opengl`): FastSLAM 2.0's blocks as GLSL compute shaders through moderngl, headless on EGL."""
