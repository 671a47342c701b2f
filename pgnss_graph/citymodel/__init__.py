"""City models: building footprints (GeoJSON), triangle meshes, ray casting (Open3D)."""
