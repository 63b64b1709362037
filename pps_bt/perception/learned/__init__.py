"""Learned perception: a keypoint network and a teachable object recogniser (torch, CPU).
"""
