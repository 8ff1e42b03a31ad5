from setuptools import find_packages, setup

package_name = 'gen3_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='USV arm stabilisation maintainers',
    maintainer_email='maintainers@usv-arm.invalid',
    description='Kinova Gen3 7-DoF rigid-body dynamics on a moving (ship) base, with per-joint velocity servos; clock master in lockstep.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'sim_node = gen3_sim.entry_points:sim_node',
        ],
    },
)
