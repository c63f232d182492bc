"""Camera geometry every stage shares, in numpy and torch: the camera batch (OpenCV convention),
pixel rays with near/far from the scene's bounding sphere, similarity transforms and camera rigs."""
