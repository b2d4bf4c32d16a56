"""The course controllers' names and their CRS_CTRL values (thesis 3.6, 3.8, 3.9), apart from
the controllers themselves: a ground station names a controller without loading the compiled
kernels that run it."""

#: Names accepted by :func:`autopilot.control.course_controller.make_course_controller`.
COURSE_CONTROLLERS = ("pid", "pidsmc", "stc")
#: The CRS_CTRL parameter's value of each controller.
COURSE_CONTROLLER_VALUES = {"pid": 0, "pidsmc": 1, "stc": 2}
