"""closed forms"""
