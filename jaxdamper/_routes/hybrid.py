"""placeholder replaced below"""
from .base import AbstractRoute
class Hybrid(AbstractRoute):
    def run(self, scene, ts): raise NotImplementedError
    def supports(self, scene): return "not yet"
