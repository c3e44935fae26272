# Tiny planner for CPU tests (DESIGN §5).
name: tiny
