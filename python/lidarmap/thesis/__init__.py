"""The thesis's experiments on the virtual robot.

``figures`` (Figures 21-27 and Tables 2-3; ``python -m lidarmap.thesis.figures``; drawn in
``drawing``, tabled in ``tables``) and ``tuning`` (the search of the EKF's Q and R;
``lidarmap tune``).
"""
