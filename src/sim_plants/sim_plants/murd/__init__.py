"""mu-RD robot axes (Bristow & Alleyne): documented surrogate X/Y/Z closed loops, 3-D path, contour error."""
