"""Setup for taskupdate_ros: an ament_python package that also installs with plain pip."""
from glob import glob

from setuptools import Extension, find_packages, setup

package_name = "taskupdate_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    # the schemas are package data (importlib.resources finds them in every install); share/ keeps a copy
    package_data={package_name: ["py.typed", "msg_schemas/*.json", "dashboard/static/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.py")),
        ("share/" + package_name + "/config", glob("config/*")),
        ("share/" + package_name + "/msg_schemas", glob(package_name + "/msg_schemas/*.json")),
    ],
    include_package_data=True,
    # the compiled kernel of the joint synthesis search; optional: without a C compiler the install goes on
    # and synthesis runs its pure-Python reference loop (same results; taskupdate_ros.synthesis.kernel)
    ext_modules=[Extension("taskupdate_ros.synthesis._jointc", ["taskupdate_ros/synthesis/_jointc.c"],
                           extra_compile_args=["-O2"], optional=True)],
    install_requires=[
        "networkx>=3",
        "PyYAML>=6",
        "jsonschema>=4",
        # the fast path of every message's schema check (resources.fast_validator); optional: no rosdep key,
        # so a ROS install without it checks with jsonschema alone
        "jsonschema-rs>=0.29",
        "matplotlib>=3.7",
        "cyclonedds==11.0.1",
        "tqdm>=4",
        "cryptography>=41",  # Ed25519 signatures of every message (taskupdate_ros.security)
        # libsodium: the fast path of every Ed25519 check and signature (taskupdate_ros.security.ed25519; manylinux
        # wheels, no compiler; rosdep key python3-nacl); without it cryptography does both, same verdicts, slower
        "PyNaCl>=1.5",
        "aiohttp>=3.9",  # `taskupdate dashboard` only (imported by that command alone)
    ],
    extras_require={"test": ["pytest>=7", "pytest-timeout>=2", "pytest-xdist>=3", "hypothesis>=6", "ruff",
                             "types-PyYAML", "types-jsonschema", "types-tqdm", "types-networkx",
                             "mypy>=1.10", "import-linter>=2.1",
                             "selenium>=4.10"]},  # the dashboard's browser tests (Debian's chromium-driver)
    python_requires=">=3.10",
    zip_safe=True,
    maintainer="taskupdate_ros developers",
    maintainer_email="dev@taskupdate.invalid",
    description="Automated task updates of LTL specifications for heterogeneous robots.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "taskupdate = taskupdate_ros.cli.main:main",
            "robot_node = taskupdate_ros.cli.main:robot_node_entry",
            "inject_task = taskupdate_ros.cli.main:inject_entry",
            "watch = taskupdate_ros.cli.main:watch_entry",
            "simulate = taskupdate_ros.cli.main:simulate_entry",
            "viz = taskupdate_ros.cli.viz_node:main",
        ],
    },
)
