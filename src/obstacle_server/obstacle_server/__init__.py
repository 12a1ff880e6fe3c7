"""Obstacle server: static and sudden obstacles (latched), add/remove/list services, RViz/Foxglove markers."""
