from setuptools import find_packages, setup

package_name = 'gait_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    package_data={package_name: ['py.typed']},
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='gait developers',
    maintainer_email='gait@example.org',
    description='Simulated walkers with exact ground truth (synthetic walker, mocap loaders) and the bundled-bag generator. Used by tests and evaluation, never by the runtime.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={'console_scripts': [
        'make_bag = gait_sim.make_bag:main',
    ]},
)
