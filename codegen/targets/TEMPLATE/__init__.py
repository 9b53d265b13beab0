"""TEMPLATE: copy this folder to codegen/targets/<name>/ to add a target (README.md beside
this file says what each part is for). It is not registered: codegen/targets/__init__.py
lists the targets the compiler knows, and a test checks that this template names every
field a Target has and that its cost.yaml prices every cost class the compiler emits."""
from codegen.targets.target import Target

TARGET = Target(
    name="TEMPLATE",                     # the spec's target.name and the audit's --target
    chip="the part number",              # as the reports print it
    summary="one line for `pecgen targets`",
    package=__name__,                    # where cost.yaml lies (importlib.resources)
    clock_hz=100e6,                      # the clock the cost model's cycles count
    pwm_clock_hz=None,                   # the PWM time base, None without a PWM
    number_formats=("q",),               # codegen.core.numformat: the formats it computes in
    deployable=False,                    # True: a spec may name it (False: the audit's check only)
    word_bits=16,                        # the width of its char
    adc=None,                            # a codegen.targets.target.Adc, or None: the audit uses cost.yaml's figure
    design_rates=None,                   # pecgen new: (one decision per period up to, Hz; decisions at most, Hz), or None
    spec_note="",                        # the comment pecgen new writes beside target.name
)
