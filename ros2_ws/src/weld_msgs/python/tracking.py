"""What a weld_msgs/SeamPath on /weld/seam_tracked says when it has no seam (found=false):
the start of its reason, so the detector that writes it, the driver that acts on it and the
report that counts it read the same words. Installed as ``weld_msgs.tracking``.

- FLASH_PREFIX: the frame was flooded by an arc flash and rejected; nothing was measured.
- END_OF_SEAM_PREFIX: the torch is on the last stretch of the seam, too little of it is left
  in view ahead of the torch to measure; the seam is not lost.
Any other reason: the seam ahead of the torch was looked for and not found (lost).
"""

FLASH_PREFIX = 'flash frame rejected: '
END_OF_SEAM_PREFIX = 'end of the seam: '
