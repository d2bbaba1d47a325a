"""A stand-in for Rockchip's rknn-toolkit-lite2 on the host, for tests/deploy/test_board_guide.py (see api.py)."""
