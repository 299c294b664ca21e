"""The laser adapter: point landmarks (with a descriptor such as a trunk's diameter) from raw 2-D scans."""
