"""Rasterisation (numpy / OpenCV, no bpy): a z-buffer, occlusion-aware curve masks, label QA."""
