"""The camera adapter: FAST corners, ZSSD matching on the best particle's predictions, new inverse-depth
landmarks from unmatched corners (the paper's sections 2.1 and 3.1)."""
