"""placeholder replaced below"""
from .base import AbstractRoute
class Smooth(AbstractRoute):
    def run(self, scene, ts): raise NotImplementedError
    def supports(self, scene): return "not yet"
