from glob import glob

from setuptools import find_packages, setup

package_name = 'usv_arm_common'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='USV arm stabilisation maintainers',
    maintainer_email='maintainers@usv-arm.invalid',
    description='The Kinova Gen3 7-DoF model (URDF, kinematics, dynamics, limits, joint lag), rotations, geodesy, '
                'base-motion samples and node plumbing that every package shares.',
    license='Apache-2.0',
    tests_require=['pytest'],
)
