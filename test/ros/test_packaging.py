"""
Packaging: colcon installs an ament_python package that ``ros2 run`` can start.

The repository is built once per session with colcon into a temporary directory; the
tests check the install layout, start the installed executable the way ``ros2 run`` finds
it (ament index prefix + ``lib/<package>``, the install's site-packages on PYTHONPATH) and
talk to it over DDS. ``launch`` and ``launch_ros`` are not installable here, so the launch
file is compiled and read as a syntax tree.
"""

import ast
import os
import py_compile
import signal
import subprocess
import sys

import pytest

from ros_harness import CONFIG, REPO, ros_env, TIMEOUT_S

PACKAGE = 'tirecav_ros'
LAUNCH = os.path.join(REPO, 'launch', 'spindle_loads.launch.py')
PY = f'python{sys.version_info.major}.{sys.version_info.minor}'


@pytest.fixture(scope='session')
def install(tmp_path_factory):
    """Build the repository with colcon once; return the install base."""
    base = tmp_path_factory.mktemp('colcon')
    env = dict(os.environ)
    env['PATH'] = os.path.join(sys.prefix, 'bin') + os.pathsep + env.get('PATH', '')
    colcon = os.path.join(sys.prefix, 'bin', 'colcon')
    if not os.access(colcon, os.X_OK):
        pytest.skip('colcon is not installed in this environment')
    cmd = [colcon, '--log-base', str(base / 'log'), 'build', '--base-paths', REPO,
           '--build-base', str(base / 'build'), '--install-base', str(base / 'install')]
    done = subprocess.run(cmd, env=env, cwd=str(base), capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, f'colcon build failed:\n{done.stdout}\n{done.stderr}'
    return base / 'install'


def test_colcon_test_runs_the_pytest_suite(install):
    """
    ``colcon test`` finds the pytest suite (setup.py's test extra) and runs it.

    With ``--pytest-args`` it runs a chosen subset, here one quick file (the fast subset
    of docs/roads-and-bags.md is the same mechanism); colcon's JUnit result must count
    its tests, all passed. Without the test extra colcon ran 0 tests and passed.
    """
    base = install.parent
    env = dict(os.environ)
    env['PATH'] = os.path.join(sys.prefix, 'bin') + os.pathsep + env.get('PATH', '')
    colcon = os.path.join(sys.prefix, 'bin', 'colcon')
    common = [colcon, '--log-base', str(base / 'log')]
    done = subprocess.run(
        common + ['test', '--base-paths', REPO, '--build-base', str(base / 'build'),
                  '--install-base', str(install), '--pytest-args',
                  'test/ros/test_conversions.py'],
        env=env, cwd=str(base), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f'colcon test failed:\n{done.stdout}\n{done.stderr}'
    result = subprocess.run(common + ['test-result', '--test-result-base',
                                      str(base / 'build'), '--all'],
                            env=env, cwd=str(base), capture_output=True, text=True,
                            timeout=60)
    import re
    counts = re.search(r'Summary: (\d+) tests, (\d+) errors, (\d+) failures', result.stdout)
    assert counts is not None, result.stdout + result.stderr
    tests, errors, failures = map(int, counts.groups())
    assert tests > 0 and errors == failures == 0, result.stdout


def test_install_layout(install):
    """Executable, ament index marker, manifest, config and launch file are installed."""
    pkg = install / PACKAGE
    for rel in (f'lib/{PACKAGE}/spindle_loads_node', f'lib/{PACKAGE}/tirecav',
                f'share/ament_index/resource_index/packages/{PACKAGE}',
                f'share/{PACKAGE}/package.xml',
                f'share/{PACKAGE}/config/tire_195_65R15.yaml',
                f'share/{PACKAGE}/launch/spindle_loads.launch.py',
                f'lib/{PY}/site-packages/tirecav_ros/spindle_loads_node.py',
                f'lib/{PY}/site-packages/tirecav_core/parameters.py'):
        assert (pkg / rel).exists(), f'{rel} missing from the colcon install'
    assert os.access(pkg / 'lib' / PACKAGE / 'spindle_loads_node', os.X_OK)
    assert (install / 'setup.bash').exists()


def _launch_tree():
    with open(LAUNCH, encoding='utf-8') as f:
        return ast.parse(f.read(), LAUNCH)


def test_launch_file_compiles_and_names_installed_files(install, tmp_path):
    """The launch file compiles; its executable and params file are in the install."""
    py_compile.compile(LAUNCH, cfile=str(tmp_path / 'launch.pyc'), doraise=True)
    tree = _launch_tree()
    consts = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and \
                isinstance(node.targets[0], ast.Name):
            try:
                consts[node.targets[0].id] = ast.literal_eval(node.value)
            except ValueError:
                pass
    assert consts['PACKAGE'] == PACKAGE
    assert consts['NODE_NAME'] == 'spindle_loads'
    assert consts['WHEELS'] == ('fl', 'fr', 'rl', 'rr')
    pkg = install / PACKAGE
    assert (pkg / 'lib' / PACKAGE / consts['EXECUTABLE']).exists()
    assert (pkg / 'share' / PACKAGE / 'config' / consts['PARAMS_FILE']).exists()
    functions = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in functions
    # One Node action per wheel, with namespace, parameters and the joint_states remap.
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, 'id', '') == 'Node']
    assert len(calls) == 1
    keywords = {k.arg: k.value for k in calls[0].keywords}
    assert {'package', 'executable', 'name', 'namespace', 'parameters',
            'remappings'} <= set(keywords)
    remap = ast.literal_eval(keywords['remappings'].elts[0].elts[0])
    assert (remap, consts['JOINT_STATES']) == ('joint_states', '/joint_states')


def test_launch_dependencies_are_declared():
    """package.xml declares launch and launch_ros, which the launch file imports."""
    import xml.etree.ElementTree as ET
    root = ET.parse(os.path.join(REPO, 'package.xml')).getroot()
    depends = {e.text for e in root if e.tag.endswith('depend')}
    imported = set()
    for node in ast.walk(_launch_tree()):
        if isinstance(node, ast.ImportFrom) and node.module:
            imported.add(node.module.split('.')[0])
    assert {'launch', 'launch_ros', 'ament_index_python'} <= imported
    assert {'launch', 'launch_ros', 'ament_index_python'} <= depends


def test_launch_parameters_match_each_wheel_as_rcl_does(tmp_path):
    """Per-wheel sections give each wheel its own value; /** and later sections apply."""
    from tirecav_ros.wheels import node_parameters
    path = tmp_path / 'car.yaml'
    path.write_text('/**:\n  ros__parameters: {tire: {width: 0.195}, qos_depth: 10}\n'
                    '/fl/spindle_loads:\n  ros__parameters: {tire: {width: 0.205}}\n'
                    '/rr/spindle_loads:\n  ros__parameters: {tire: {width: 0.255}}\n'
                    'rl:\n  spindle_loads:\n    ros__parameters: {tire: {width: 0.215}}\n'
                    '/*/spindle_loads:\n  ros__parameters: {qos_depth: 20}\n',
                    encoding='utf-8')
    widths = {w: node_parameters(str(path), f'/{w}/spindle_loads')['tire.width']
              for w in ('fl', 'fr', 'rl', 'rr')}
    assert widths == {'fl': 0.205, 'fr': 0.195, 'rl': 0.215, 'rr': 0.255}
    assert node_parameters(str(path), '/fl/spindle_loads')['qos_depth'] == 20
    # The installed default file (/**/spindle_loads) matches every wheel and the root.
    for fqn in ('/fl/spindle_loads', '/spindle_loads'):
        assert node_parameters(CONFIG, fqn)['tire.width'] == 0.195
    from tirecav_core.errors import ParameterError
    only = tmp_path / 'only.yaml'
    only.write_text('spindle_loads:\n  ros__parameters: {qos_depth: 5}\n', encoding='utf-8')
    with pytest.raises(ParameterError, match='no section matches node /fl/spindle_loads'):
        node_parameters(str(only), '/fl/spindle_loads')


def test_launch_file_builds_every_variant_before_the_wheels_subscribe():
    """
    The launch file's wheels: the file's sections, the wheel's values, variants first.

    ``launch_parameters`` is what the launch file passes each Node (it calls it with its
    ``variants_before_subscribing`` argument, default true, docs/node.md start-up).
    """
    from tirecav_ros.wheels import launch_parameters
    fr = launch_parameters(CONFIG, 'fr')
    assert fr['tire.width'] == 0.195 and fr['frame_id'] == 'fr_wheel_hub'
    assert fr['output.wheel_side'] == 'right' and fr['wheel_joint'] == 'fr_wheel_joint'
    assert fr['variants_before_subscribing'] is True
    assert launch_parameters(CONFIG, 'fl', False)['variants_before_subscribing'] is False
    tree = _launch_tree()
    declared = [ast.literal_eval(n.args[0]) for n in ast.walk(tree)
                if isinstance(n, ast.Call) and getattr(n.func, 'id', '') ==
                'DeclareLaunchArgument']
    assert declared == ['params_file', 'variants_before_subscribing']
    defaults = [ast.literal_eval(k.value) for n in ast.walk(tree) if isinstance(n, ast.Call)
                and getattr(n.func, 'id', '') == 'DeclareLaunchArgument'
                for k in n.keywords if k.arg == 'default_value' and
                isinstance(k.value, ast.Constant)]
    assert defaults == ['true']
    calls = {n.func.attr for n in ast.walk(tree) if isinstance(n, ast.Call)
             and isinstance(n.func, ast.Attribute)}
    assert 'launch_parameters' in calls


@pytest.mark.dds
def test_installed_executable_runs_like_ros2_run(install, ros, monkeypatch, tmp_path,
                                                 small_params):
    """
    Resolve the executable as ``ros2 run`` does, start it, and exchange messages.

    ``ament_index_python.get_package_prefix`` with AMENT_PREFIX_PATH set to the install
    gives the prefix; the executable is ``<prefix>/lib/<package>/spindle_loads_node``. It
    reads the installed parameters file (plus the coarse mode set, to build quickly) and
    answers 5 road samples with 5 wrenches carrying their stamps.
    """
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    pkg_prefix = str(install / PACKAGE)
    monkeypatch.setenv('AMENT_PREFIX_PATH', pkg_prefix)
    prefix = get_package_prefix(PACKAGE)
    assert prefix == pkg_prefix
    exe = os.path.join(prefix, 'lib', PACKAGE, 'spindle_loads_node')
    params = os.path.join(get_package_share_directory(PACKAGE), 'config',
                          'tire_195_65R15.yaml')
    site = os.path.join(prefix, 'lib', PY, 'site-packages')
    env = ros_env(ros.domain_id, AMENT_PREFIX_PATH=pkg_prefix,
                  PYTHONPATH=site + os.pathsep + os.environ.get('PYTHONPATH', ''))
    log = open(tmp_path / 'installed_node.log', 'wb')
    proc = subprocess.Popen([exe, '--ros-args', '--params-file', params,
                             '--params-file', small_params], env=env,
                            stdout=log, stderr=subprocess.STDOUT)
    try:
        wheel = ros.wheel('')
        wheel.handshake()
        t0 = 1_700_000_000_000_000_000
        stamps = [t0 + k * 1_000_000 for k in range(5)]
        out = wheel.stream(stamps, [0.0, 1e-4, 2e-4, 1e-4, 0.0], timeout=TIMEOUT_S)
        from tirecav_ros.conversions import stamp_to_ns
        assert [stamp_to_ns(m.header.stamp) for m in out] == stamps
        assert wheel.get_parameters(['tire.width'])['tire.width'] == 0.195
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            status = proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            status = proc.wait()
        log.close()
    with open(tmp_path / 'installed_node.log', encoding='utf-8', errors='replace') as f:
        text = f.read()
    assert status == 0, text
    # The installed copy ran, not the source tree (which the venv also has, editable):
    # with this environment the interpreter imports the install's module first.
    probe = subprocess.run(
        [sys.executable, '-c', 'import tirecav_ros; print(tirecav_ros.__file__)'],
        env=env, capture_output=True, text=True, timeout=60, cwd=str(tmp_path))
    assert probe.stdout.strip().startswith(site), probe.stdout + probe.stderr
    installed_config = install / PACKAGE / 'share' / PACKAGE / 'config'
    assert os.path.samefile(os.path.dirname(params), str(installed_config))
    assert not os.path.samefile(params, CONFIG)
