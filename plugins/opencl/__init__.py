"""The OpenCL backend (`opencl`): FastSLAM 2.0's blocks as OpenCL C kernels through pyopencl."""
