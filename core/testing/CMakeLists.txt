# Test-only support: synthetic scenes and cameras built from opencv-doc photos.
