"""G1 model loading, scene building and the Gymnasium environments."""
