"""slamcore's sensor adapters, one folder each (camera; laser in its own issue), registered through the
`slamcore` entry-point group like any third-party plugin."""
