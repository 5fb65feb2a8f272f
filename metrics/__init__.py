"""Pure metric functions (installed as ``sfmbench.metrics``): depth, disparity, pose, segmentation, flow."""
