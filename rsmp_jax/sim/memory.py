"""What simulating an episode costs in memory, for the bounds checked before any work starts
(`rsmp simulate`, `rsmp build-dataset`).

    episode_memory(width, height, steps) -> bytes one worker needs for an episode of width x height frames
"""

# memory of one worker per image pixel: the renderer's float64 work arrays (measured: peak RSS of a
# 2-step episode at 512x512 against 128x128, about 300 bytes a pixel) and each step's stored frame
# (rgb 3 + depth 4 + semantic 1 bytes)
RENDER_BYTES_PER_PIXEL, FRAME_BYTES_PER_PIXEL = 290, 8


def episode_memory(width: int, height: int, steps: int) -> int:
    """Bytes one worker needs to simulate an episode of `steps` width x height frames."""
    return width * height * (RENDER_BYTES_PER_PIXEL + FRAME_BYTES_PER_PIXEL * steps)
