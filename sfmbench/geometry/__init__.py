"""Pure numpy geometry: rigid transforms, rotations, pinhole projection, lens distortion."""
