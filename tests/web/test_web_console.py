#!/usr/bin/python3
"""The web console against a running stack (issue 17): the API, then the page in headless Chromium.

One stack of two mounts (deploy/stack.sh up --mounts lmt1,lmt2 --web PORT, realtime, sim time
from 2023-03-02T04:00:00Z) serves every case (the commands go to lmt1, the console's default; lmt2
is there for the mount selector); a second lmt-web without --token-file serves the read-only case. Everything started
here is stopped by pid at the end, also on failure: the stack by stack.sh down, lmt-web, and
chromedriver with the browser processes under it. Each browser case saves a PNG into --out.

usage: test_web_console.py --bin BUILD/bin --out DIR --domain N --port P [--api-only]
"""
import argparse
import json
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest
import urllib.error
import urllib.request

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ARGS = None
CTX = {}


# ---- processes ---------------------------------------------------------------------------------
def descendants(pid):
    """Every process under pid (from /proc), children first."""
    out = []
    for p in os.listdir('/proc'):
        if not p.isdigit():
            continue
        try:
            with open(f'/proc/{p}/stat') as f:
                ppid = int(f.read().rsplit(')', 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid:
            out += descendants(int(p)) + [int(p)]
    return out


def alive(pid):
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def kill_pids(pids, grace_s=3.0):
    for p in pids:
        try:
            os.kill(p, signal.SIGTERM)
        except ProcessLookupError:
            pass
    end = time.monotonic() + grace_s
    while time.monotonic() < end and any(alive(p) for p in pids):
        time.sleep(0.05)
    for p in pids:
        if alive(p):
            try:
                os.kill(p, signal.SIGKILL)
            except ProcessLookupError:
                pass


def lmtctl(*words, timeout=10):
    r = subprocess.run([os.path.join(ARGS.bin, 'lmtctl'), '--domain', str(ARGS.domain), *words],
                       capture_output=True, text=True, timeout=timeout + 5)
    return r


def lmtctl_status():
    r = lmtctl('--json', 'status')
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


# ---- HTTP --------------------------------------------------------------------------------------
def http(method, path, body=None, token=None, port=None, raw=None, headers=None):
    """(status, parsed JSON or text) of one request; never raises for an HTTP status."""
    url = f'http://127.0.0.1:{port or ARGS.port}{path}'
    data = raw if raw is not None else (json.dumps(body).encode() if body is not None else None)
    h = {'Content-Type': 'application/json'}
    if token is not None:
        h['Authorization'] = 'Bearer ' + token
    h.update(headers or {})
    req = urllib.request.Request(url, data=data, method=method, headers=h)
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            code, text = r.status, r.read().decode()
    except urllib.error.HTTPError as e:
        code, text = e.code, e.read().decode()
    try:
        return code, json.loads(text)
    except json.JSONDecodeError:
        return code, text


def http_headers(method, path, port=None, headers=None, token=None):
    """(status, headers, body text) of one request, the Host header as given (urllib keeps it)."""
    h = dict(headers or {})
    if token is not None:
        h['Authorization'] = 'Bearer ' + token
    data = b'{"name": "estop"}' if method == 'POST' else None
    req = urllib.request.Request(f'http://127.0.0.1:{port or ARGS.port}{path}', data=data, method=method, headers=h)
    try:
        r = urllib.request.urlopen(req, timeout=60)
    except urllib.error.HTTPError as e:
        r = e
    with r:
        code = r.status if hasattr(r, 'status') else r.code
        body = r.read(4096).decode(errors='replace') if path != '/api/stream' or code != 200 else ''  # a stream never ends
        return code, r.headers, body


def write_private(path, text):
    """A token file as the README makes it (umask 077): mode 0600 from its creation."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, 'w') as f:
        f.write(text)
    os.chmod(path, 0o600)


def wait_for(what, pred, timeout_s, period_s=0.2):
    end = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < end:
        last = pred()
        if last:
            return last
        time.sleep(period_s)
    raise AssertionError(f'not within {timeout_s} s: {what} (last: {last})')


def fingerprint(s):
    """What a refused command must not change."""
    return {k: s[k] for k in ('controller', 'target', 'offset_arcsec', 'estop', 'parked', 'switches')}


def start_web(port, token_file=None):
    cmd = [os.path.join(ARGS.bin, 'lmt-web'), '--domain', str(ARGS.domain), '--http', f'127.0.0.1:{port}']
    if token_file:
        cmd += ['--token-file', token_file]
    log = open(os.path.join(CTX['tmp'], f'lmt-web-{port}.log'), 'w')
    p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    CTX['pids'].append(p.pid)
    def up():
        if p.poll() is not None:
            raise AssertionError(f'lmt-web on {port} exited with status {p.returncode}')
        try:
            return http('GET', '/api/info', port=port)[0] == 200
        except urllib.error.URLError:
            return False  # not listening yet
    wait_for(f'lmt-web on {port}', up, 20)
    return p


def set_up():
    CTX['tmp'] = tempfile.mkdtemp(prefix='lmt-web-test-')
    CTX['pids'] = []
    CTX['token'] = secrets.token_hex(16)  # alice's: an operator
    CTX['observer_token'] = secrets.token_hex(16)  # bob's: an observer
    CTX['token_file'] = os.path.join(CTX['tmp'], 'token')
    write_private(CTX['token_file'], f"# the night's people\nalice operator {CTX['token']}\n"
                                     f"bob observer {CTX['observer_token']}\n")
    os.makedirs(ARGS.out, exist_ok=True)
    env = dict(os.environ, LMT_BIN=ARGS.bin)
    CTX['stack'] = ['--domain', str(ARGS.domain), '--run-dir', os.path.join(CTX['tmp'], 'stack')]
    CTX['env'] = env
    subprocess.run([os.path.join(REPO, 'deploy', 'stack.sh'), 'up', *CTX['stack'], '--start', '2023-03-02T04:00:00Z',
                    '--mounts', 'lmt1,lmt2', '--web', str(ARGS.port), '--web-token-file', CTX['token_file']], env=env, check=True,
                   stdout=sys.stderr)
    CTX['read_only'] = start_web(ARGS.port + 1)


def tear_down():
    pids = CTX.get('pids', [])
    kill_pids([d for p in pids for d in descendants(p)] + pids)  # chromedriver's browsers too
    if 'stack' in CTX:
        subprocess.run([os.path.join(REPO, 'deploy', 'stack.sh'), 'down', *CTX['stack']], env=CTX['env'],
                       stdout=sys.stderr)
    shutil.rmtree(CTX.get('tmp', ''), ignore_errors=True)


def command(name, args=None, mount=None, token=None):
    body = {'name': name, 'args': args or {}}
    if mount:
        body['mount'] = mount
    return http('POST', '/api/commands', body, token=CTX['token'] if token is None else token)


# ---- API ---------------------------------------------------------------------------------------
class Api(unittest.TestCase):
    def test_1_status_is_lmtctls(self):
        code, s = http('GET', '/api/status')
        self.assertEqual(code, 200, s)
        ref = lmtctl_status()
        self.assertEqual(list(s.keys()), list(ref.keys()))  # the same fields in the same order
        for k in ('mount_id', 'controller', 'target', 'parked', 'estop'):
            self.assertEqual(s[k], ref[k], k)
        code, s2 = http('GET', '/api/status?mount=lmt1')
        self.assertEqual(code, 200)
        self.assertGreater(s2['loop']['steps'], s['loop']['steps'] - 1)
        code, m = http('GET', '/api/mounts')
        wait_for('both mounts', lambda: http('GET', '/api/mounts')[1]['mounts'] == ['lmt1', 'lmt2'], 10)
        code, m = http('GET', '/api/mounts')
        self.assertEqual((code, m['mounts'], m['default']), (200, ['lmt1', 'lmt2'], 'lmt1'))
        code, cat = http('GET', '/api/catalogue')
        names = [c['name'] for c in cat]
        self.assertIn('Regulus', names)
        with open(os.path.join(REPO, 'deploy', 'catalogue', 'bright_stars.csv')) as f:
            rows = [r for r in f.read().splitlines() if r.strip() and not r.startswith('#')][1:]  # after the header
        self.assertEqual(len(names), len(rows))
        code, sky = http('GET', '/api/sky?star=Regulus')
        self.assertEqual(code, 200, sky)
        self.assertGreater(len(sky['path']['path']), 100)
        self.assertGreater(sky['limits']['keyhole_radius_deg'], 0)

    def test_2_command_round_trip(self):
        code, r = command('track', {'star': 'Regulus'})
        self.assertEqual(code, 200, r)
        self.assertEqual(r['final'], 'COMPLETE')  # on target: the track's ack waits for the join (issue 23)
        self.assertEqual(r['acks'][0]['state'], 'ACCEPTED')
        etas = [a['expected_duration_s'] for a in r['acks'] if a['state'] == 'IN_PROGRESS']
        self.assertTrue(any(e > 0 for e in etas), r['acks'])  # the join's ETA, announced once planned
        wait_for('/api/status on target', lambda: http('GET', '/api/status')[1]['on_target'], 5)
        self.assertEqual(r['acks'][-1]['owner'], 'lmt-ephemeris')
        self.assertEqual({a['operator'] for a in r['acks']}, {'alice'}, r['acks'])  # the token's name, in every ack
        wait_for('lmtctl shows the track', lambda: lmtctl_status()['target'] == 'Regulus', 10)
        wait_for('/api/status shows the track', lambda: http('GET', '/api/status')[1]['target'] == 'Regulus', 5)

    def test_3_events_are_lmtctls(self):
        # Each event lmt-web holds is one lmtctl prints, and lmt-web holds every one lmtctl printed.
        code, first = http('GET', '/api/events')
        self.assertEqual(code, 200, first)
        ours = set(lmtctl('--json', 'events').stdout.splitlines())
        code, second = http('GET', '/api/events?mount=lmt1')
        line = lambda e: json.dumps(e, separators=(',', ':'), ensure_ascii=False)  # noqa: E731
        self.assertLessEqual({line(e) for e in first['events']}, ours)
        self.assertLessEqual(ours, {line(e) for e in second['events']})

    def test_4_bad_input_is_4xx_and_changes_nothing(self):
        before = fingerprint(lmtctl_status())
        t = CTX['token']
        cases = [  # (body bytes, expected status, field)
            (b'{"name": "track", "args": ', 400, 'body'),
            (b'not json at all', 400, 'body'),
            (b'[1, 2]', 400, 'body'),
            (b'', 400, 'body'),
            (b'{"name": "launch"}', 400, 'name'),
            (b'{"args": {}}', 400, 'name'),
            (b'{"name": 7}', 400, 'name'),
            (b'{"name": "track", "args": [1]}', 400, 'args'),
            (b'{"name": "stop", "mount": ""}', 400, 'mount'),
            (b'{"name": "stop", "mount": "nosuchmount"}', 404, 'mount'),
            (b'{"name": "stop", "colour": "red"}', 400, 'colour'),
            (b'{"name": "slew", "args": {"az_deg": 400, "alt_deg": 45}}', 422, 'args.az_deg'),
            (b'{"name": "slew", "args": {"az_deg": "north", "alt_deg": 45}}', 422, 'args.az_deg'),
            (b'{"name": "track", "args": {"star": "Nosuchstar"}}', 422, None),
            (b'{"name": "track", "args": {"ra": "25h", "dec": "+11d58m02s"}}', 422, 'args.ra'),
            (b'{"name": "track", "args": {"ra": "10h08m22.3s", "dec": "+11:60:00"}}', 422, 'args.dec'),
            (b'{"name": "track", "args": {"ra": "10h08m22.3s", "ra_deg": 152, "dec": 12}}', 422, 'args.ra'),
            (b'{"name": "track", "args": {"ra": 152.09, "dec": 12, "frame": "fk5"}}', 422, 'args.frame'),
            (b'{"name": "controller", "args": {"controller": "pid"}}', 422, None),
            (b'{"name": "offset", "args": {"daz_arcsec": 1e9, "dalt_arcsec": 0}}', 422, None),
            (b'{"name": "stop", "args": {"now": true}}', 422, None),
            (b'{"name": "' + b'x' * 70000 + b'"}', 413, 'body'),
        ]
        for body, status, field in cases:
            code, r = http('POST', '/api/commands', raw=body, token=t)
            self.assertEqual(code, status, (body[:80], r))
            self.assertIsInstance(r, dict, body[:80])
            self.assertTrue(r.get('error'), (body[:80], r))
            if field:
                self.assertEqual(r.get('field'), field, (body[:80], r))
        for path, status, field in [('/api/status?mount=', 400, 'mount'), ('/api/status?mount=ghost', 404, 'mount'),
                                    ('/api/sky?hours=-1', 400, 'hours'), ('/api/sky?hours=abc', 400, 'hours'),
                                    ('/api/sky?star=Nosuchstar', 404, 'star'), ('/api/nothing', 404, 'path')]:
            code, r = http('GET', path)
            self.assertEqual((code, r.get('field')), (status, field), (path, r))
        time.sleep(0.5)
        self.assertEqual(fingerprint(lmtctl_status()), before)

    def test_5_no_token_no_command(self):
        before = fingerprint(lmtctl_status())
        code, r = http('POST', '/api/commands', {'name': 'estop'})
        self.assertEqual((code, r['field']), (401, 'token'), r)
        code, r = command('estop', token='wrong-' + CTX['token'])  # nobody's token: 401
        self.assertEqual((code, r['field']), (401, 'token'), r)
        code, r = http('POST', '/api/commands', {'name': 'estop'}, headers={'Authorization': 'Basic Zm9vOmJhcg=='})
        self.assertEqual(code, 401, r)
        code, r = command('estop', token=CTX['observer_token'])  # an observer's: 403, naming who
        self.assertEqual((code, r['field']), (403, 'token'), r)
        self.assertIn("'bob' is an observer", r['error'])
        self.assertEqual(http('GET', '/api/whoami', token=CTX['token']), (200, {'name': 'alice', 'role': 'operator'}))
        self.assertEqual(http('GET', '/api/whoami', token=CTX['observer_token']), (200, {'name': 'bob', 'role': 'observer'}))
        self.assertEqual(http('GET', '/api/whoami', token='x' * 32)[0], 401)
        code, r = http('POST', '/api/commands', {'name': 'estop'}, token=CTX['token'], port=ARGS.port + 1)
        self.assertEqual((code, r['field']), (403, 'token'), r)
        self.assertIn('read-only', r['error'])
        time.sleep(0.5)
        self.assertEqual(fingerprint(lmtctl_status()), before)
        self.assertFalse(lmtctl_status()['estop'])


    def test_6_host_header_and_framing(self):
        """Every answer forbids framing; a Host that is not the console's (DNS rebinding) gets 421."""
        before = fingerprint(lmtctl_status())
        for port in (ARGS.port, ARGS.port + 1):
            for method, path in (('GET', '/'), ('GET', '/app.js'), ('GET', '/api/info'), ('GET', '/api/status'),
                                 ('GET', '/api/nope'), ('GET', '/api/status?mount=nope'), ('GET', '/api/stream'),
                                 ('POST', '/api/commands')):
                for host in (f'127.0.0.1:{port}', f'localhost:{port}', f'evil.example.com:{port}'):
                    code, h, body = http_headers(method, path, port=port, headers={'Host': host})
                    what = (method, path, host, code)
                    self.assertEqual(h.get('X-Frame-Options'), 'DENY', what)
                    csp = h.get('Content-Security-Policy', '')
                    self.assertIn("frame-ancestors 'none'", csp, what)
                    self.assertIn("default-src 'self'", csp, what)
                    self.assertEqual(h.get('X-Content-Type-Options'), 'nosniff', what)
                    if host.startswith('evil'):
                        self.assertEqual(code, 421, what)
                        r = json.loads(body)
                        self.assertEqual(r['field'], 'Host', r)
                        self.assertIn(host, r['error'])
                        self.assertIn(f'127.0.0.1:{port}', r['error'])
                    elif path in ('/api/nope', '/api/status?mount=nope'):
                        self.assertEqual(code, 404, what)
                    elif method == 'POST':
                        self.assertEqual(code, 401 if port == ARGS.port else 403, what)  # no token / read-only
                    else:
                        self.assertEqual(code, 200, what)
        # With the token, from a rebinding page: refused before the command, nothing changes.
        code, _, body = http_headers('POST', '/api/commands', headers={'Host': 'evil.example.com'}, token=CTX['token'])
        self.assertEqual(code, 421, body)
        time.sleep(0.5)
        self.assertEqual(fingerprint(lmtctl_status()), before)
        self.assertFalse(lmtctl_status()['estop'])

    def test_7_a_token_file_others_can_read_is_refused(self):
        path = os.path.join(CTX['tmp'], 'token-0644')
        write_private(path, CTX['token'] + '\n')
        os.chmod(path, 0o644)
        r = subprocess.run([os.path.join(ARGS.bin, 'lmt-web'), '--domain', str(ARGS.domain), '--http',
                            f'127.0.0.1:{ARGS.port + 2}', '--token-file', path], capture_output=True, text=True,
                           timeout=30)
        self.assertEqual(r.returncode, 2, r.stderr)
        for want in (path, 'mode 0644', f"chmod 600 '{path}'"):
            self.assertIn(want, r.stderr)
        self.assertNotIn(CTX['token'], r.stderr + r.stdout)
        code, _ = http('GET', '/api/info', port=ARGS.port)  # the running console is untouched
        self.assertEqual(code, 200)


    def test_8_a_night_plan_is_shown_and_aborted(self):
        """lmtctl plan runs a plan; /api/plan (and the page, Browser.test_1) shows its step, who runs it
        and how it ended; SIGINT aborts it, saying where."""
        path = os.path.join(CTX['tmp'], 'plan.json')
        with open(path, 'w') as f:
            json.dump({'name': 'test night', 'commands': [
                {'name': 'stop'},
                {'after': 'previous', 'name': 'wait', 'args': {'duration_s': 60}},
                {'after': 'previous', 'name': 'park'}]}, f)
        p = subprocess.Popen([os.path.join(ARGS.bin, 'lmtctl'), '--domain', str(ARGS.domain), '--operator', 'carol',
                              'plan', path], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        CTX['pids'].append(p.pid)
        try:
            def waiting():
                plan = http('GET', '/api/plan')[1]['plan']
                return plan and plan['run_id'] and plan['step'] == 2 and plan['state'] == 'RUNNING' and plan
            plan = wait_for('/api/plan at the wait', waiting, 30)
            self.assertEqual((plan['plan'], plan['operator_name'], plan['steps'], plan['step_text']),
                             ('test night', 'carol', 3, 'wait 60 s'), plan)
            self.assertGreater(plan['eta_s'], 30, plan)
            self.assertFalse(plan['lost'], plan)
            p.send_signal(signal.SIGINT)
            out, err = p.communicate(timeout=20)
        finally:
            if p.poll() is None:
                p.kill()
        self.assertEqual(p.returncode, 130, err)
        self.assertIn('[1/3] stop: COMPLETE by lmt-axis-controller', out)
        self.assertIn("plan 'test night' ABORTED: aborted at step 2/3 (wait 60 s)", out)
        plan = wait_for('/api/plan ABORTED', lambda: (lambda q: q['state'] == 'ABORTED' and q)(
            http('GET', '/api/plan')[1]['plan']), 10)
        self.assertIn('aborted at step 2/3 (wait 60 s)', plan['reason'])
        # An estop while a plan runs stops it there, saying so; the plan sends nothing more.
        p = subprocess.Popen([os.path.join(ARGS.bin, 'lmtctl'), '--domain', str(ARGS.domain), '--operator', 'carol',
                              'plan', path], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        CTX['pids'].append(p.pid)
        try:
            wait_for('/api/plan at the wait again', waiting, 30)
            self.assertEqual(command('estop')[0], 200)
            out, err = p.communicate(timeout=20)
        finally:
            if p.poll() is None:
                p.kill()
            reset = command('reset')  # asserted below, so that it never hides what failed above
        self.assertEqual(reset[0], 200, reset)
        self.assertEqual(p.returncode, 2, err)
        self.assertIn("plan 'test night' STOPPED: step 2/3 (wait 60 s): the mount's emergency stop latched; "
                      "nothing more sent", out)
        self.assertNotIn('[3/3]', out)
        plan = wait_for('/api/plan STOPPED', lambda: (lambda q: q['state'] == 'STOPPED' and q)(
            http('GET', '/api/plan')[1]['plan']), 10)
        self.assertIn('emergency stop latched', plan['reason'])
        code, r = http('GET', '/api/plan?mount=ghost')
        self.assertEqual((code, r['field']), (404, 'mount'), r)


    def test_9_an_alarm_is_listed_acknowledged_by_its_operator_and_gone_once_cleared(self):
        """The plant's estop trip is an alarm (an ERROR of lmt-plant, a latched condition): listed
        ACTIVE; an observer may not acknowledge it, an operator does (ack_alarm, named in the list
        and in an Event); the reset's re-arm clears it and, acknowledged, it leaves the list."""
        def alarm(code, source='lmt-plant'):
            for a in http('GET', '/api/status')[1]['alarms']:
                if (a['source'], a['code']) == (source, code):
                    return a
            return None
        self.assertEqual(command('estop')[0], 200)
        # (test_8's estop left it listed CLEARED, not acknowledged: this one raises it again.)
        a = wait_for('the estop alarm', lambda: (lambda x: x and x['state'] == 'ACTIVE' and x)(alarm('estop')), 10)
        self.assertEqual((a['state'], a['severity'], a['acknowledged']), ('ACTIVE', 'ERROR', False), a)
        code, r = command('ack_alarm', {'source': 'lmt-plant', 'code': 'estop'}, token=CTX['observer_token'])
        self.assertEqual(code, 403, r)
        code, r = command('ack_alarm', {'source': 'lmt-plant', 'code': 'no_such_code'})
        self.assertEqual(code, 422, r)
        self.assertIn('no alarm lmt-plant no_such_code on lmt1 (listed: ', r['error'])
        self.assertFalse(alarm('estop')['acknowledged'])
        code, r = command('ack_alarm', {'source': 'lmt-plant', 'code': 'estop'})
        self.assertEqual((code, r['final']), (200, 'COMPLETE'), r)
        a = wait_for('acknowledged', lambda: (lambda x: x and x['acknowledged'] and x)(alarm('estop')), 5)
        self.assertEqual((a['acknowledged_by'], a['state']), ('alice', 'ACTIVE'), a)
        events = http('GET', '/api/events')[1]['events']
        self.assertTrue(any(e['code'] == 'alarm_acknowledged' and 'lmt-plant estop acknowledged by alice' in e['text']
                            for e in events), events[-5:])
        self.assertEqual(command('reset')[0], 200)
        wait_for('the estop alarm gone (cleared by the re-arm, acknowledged)', lambda: alarm('estop') is None, 10)
        # The controller's own record of the estop: its reset is that alarm's return.
        self.assertFalse(any(x['state'] == 'ACTIVE' and x['source'] == 'lmt-axis-controller'
                             for x in http('GET', '/api/status')[1]['alarms']))


# ---- the page in headless Chromium ------------------------------------------------------------
class Browser(unittest.TestCase):
    driver = None
    pids = []

    @classmethod
    def open(cls, port, attempts=2):
        """A headless Chromium on the console; a second try when the browser does not come up (on a
        loaded machine it can miss chromedriver's start-up deadline: "DevToolsActivePort")."""
        from selenium import webdriver
        from selenium.common.exceptions import SessionNotCreatedException
        from selenium.webdriver.chrome.service import Service
        for attempt in range(attempts):
            opts = webdriver.ChromeOptions()
            opts.binary_location = '/usr/bin/chromium'
            for a in ('--headless=new', '--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage',
                      '--window-size=1500,1150', '--no-first-run', '--disable-extensions',
                      '--user-data-dir=' + tempfile.mkdtemp(prefix='chromium-', dir=CTX['tmp'])):
                opts.add_argument(a)
            opts.set_capability('goog:loggingPrefs', {'browser': 'ALL'})
            service = Service('/usr/bin/chromedriver',
                              log_path=os.path.join(CTX['tmp'], f'chromedriver-{port}-{attempt}.log'))
            service.start()
            CTX['pids'].append(service.process.pid)
            try:
                d = webdriver.Chrome(service=service, options=opts)
            except SessionNotCreatedException:
                kill_pids(descendants(service.process.pid) + [service.process.pid])
                if attempt + 1 == attempts:
                    raise
                print(f'chromium did not start (attempt {attempt + 1}); again', file=sys.stderr, flush=True)
                continue
            except Exception:
                kill_pids(descendants(service.process.pid) + [service.process.pid])
                raise
            d.lmt_service_pid = service.process.pid
            d.get(f'http://127.0.0.1:{port}/')
            return d

    @classmethod
    def close(cls, d):
        if d is None:
            return
        under = descendants(d.lmt_service_pid)
        try:
            d.quit()
        finally:
            kill_pids(under + [d.lmt_service_pid])  # the browser's processes too, by pid

    @classmethod
    def setUpClass(cls):
        cls.driver = cls.open(ARGS.port)

    @classmethod
    def tearDownClass(cls):
        cls.close(cls.driver)

    def shot(self, name):
        self.driver.save_screenshot(os.path.join(ARGS.out, f'web_{name}.png'))

    def text(self, id_):
        return self.driver.find_element('id', id_).text

    def wait_text(self, id_, pred, timeout_s):
        return wait_for(f'#{id_}', lambda: pred(self.text(id_)) and self.text(id_), timeout_s)

    def use_token(self):
        tok = self.driver.find_element('id', 'token')
        tok.clear()
        tok.send_keys(CTX['token'])
        self.driver.find_element('id', 'token-use').click()
        self.wait_text('access', lambda t: t == 'alice (operator)', 5)

    def severe_console(self):
        return [e for e in self.driver.get_log('browser') if e['level'] == 'SEVERE']

    def test_1_page_is_live(self):
        try:
            self.wait_text('link', lambda t: t == 'live', 15)
            self.wait_text('mode', lambda t: t != '–', 10)
            if http('GET', '/api/status')[1]['mode'] not in ('TRACKING', 'SLEWING'):
                self.assertEqual(command('track', {'star': 'Regulus'})[0], 200)
            self.wait_text('mode', lambda t: t in ('TRACKING', 'SLEWING'), 10)
            first = self.text('az')
            time.sleep(1.0)
            self.wait_text('az', lambda t: t != first, 10)  # the second read differs
            self.assertNotEqual(self.text('lat-p50'), '–')
            # The recorder's health, as the API says it (RECORDING with the stack's recorder up).
            self.wait_text('record', lambda t: t.split(' ')[0] == http('GET', '/api/status')[1]['recording'], 10)
            # The sky readout (SkyReadout), as the API says it: RA in hours, the airmass.
            sky = http('GET', '/api/status')[1]['sky']
            self.assertIsNotNone(sky)
            self.wait_text('sky-icrs', lambda t: t.endswith('°') and ' h / ' in t, 10)
            self.wait_text('sky-airmass', lambda t: t != '–', 10)
            self.assertEqual(self.driver.execute_script('return document.getElementById("sky-path") !== null'), True)
            # The night plan of Api.test_8, as it ended (transient-local: the page opened after it).
            self.wait_text('plan-state', lambda t: t == 'STOPPED', 10)
            self.assertEqual(self.text('plan-operator'), 'carol')
            self.assertIn('2/3 wait 60 s', self.text('plan-step'))
            self.assertIn('emergency stop latched', self.text('plan-step'))
            self.assertEqual(self.severe_console(), [])
        finally:
            self.shot('live')

    def test_2_track_a_star_from_the_page(self):
        try:
            self.use_token()
            # Algieba: 8 deg from Regulus (the API cases' target), so the slew is short.
            code, sky = http('GET', '/api/sky?star=Algieba&hours=0.5')
            self.assertGreater(min(p[2] for p in sky['path']['path']), 20)  # up, for the whole test
            search = self.driver.find_element('id', 'star-search')
            search.clear()
            search.send_keys('algi')
            self.wait_text('star-list', lambda t: t.startswith('Algieba'), 5)
            self.driver.find_element('id', 'track-star').click()
            self.wait_text('ack-track-star', lambda t: 'COMPLETE' in t, 120)  # on target: after the join
            self.assertIn('ACCEPTED', self.text('ack-track-star'))
            self.assertIn('IN_PROGRESS by lmt-ephemeris for alice, on target in ~', self.text('ack-track-star'))
            self.wait_text('target', lambda t: t == 'Algieba', 5)
            self.wait_text('on-target', lambda t: t == 'ON TARGET', 120)
            self.assertTrue(lmtctl_status()['on_target'])
            self.assertEqual(self.severe_console(), [])
        finally:
            self.shot('on_target')

    def test_3_switch_the_law(self):
        try:
            self.use_token()
            current = http('GET', '/api/status')[1]['controller']
            law = 'idc' if current != 'idc' else 'nbc-stsm'
            from selenium.webdriver.support.ui import Select
            Select(self.driver.find_element('id', 'law-select')).select_by_value(law)
            self.driver.find_element('id', 'law-switch').click()
            self.wait_text('ack-law', lambda t: 'COMPLETE' in t, 15)
            self.wait_text('law', lambda t: t == law, 5)
            self.assertEqual(lmtctl_status()['controller'], law)
            # a refusal shows the owner's reason: the offset beyond the mount's limit
            off = self.driver.find_element('id', 'off-az')
            off.clear()
            off.send_keys('99999999')
            self.driver.find_element('id', 'offset-set').click()
            self.wait_text('ack-offset', lambda t: 'REJECTED' in t and 'refused:' in t, 10)
        finally:
            self.shot('law')

    def test_3a_radec_goes_as_typed(self):
        """RA/Dec go as typed, with the frame; a bad one comes back with the owner's reason."""
        try:
            self.use_token()
            before = fingerprint(lmtctl_status())
            for id_, typed in (('ra', '25h'), ('dec', '+11d58m02s')):
                box = self.driver.find_element('id', id_)
                box.clear()
                box.send_keys(typed)
            from selenium.webdriver.support.ui import Select
            Select(self.driver.find_element('id', 'radec-frame')).select_by_value('apparent')
            self.driver.find_element('id', 'track-radec').click()
            self.wait_text('ack-track-radec', lambda t: 'REJECTED' in t and 'hours 25 are not < 24' in t, 10)
            time.sleep(0.5)
            self.assertEqual(fingerprint(lmtctl_status()), before)
        finally:
            self.shot('radec_refused')

    def test_3b_a_body_goes_by_name(self):
        """track body: the Moon or a planet by name to lmt-ephemeris, which answers (accepted when
        it is up, refused saying when it rises otherwise); then the mount is stopped again."""
        try:
            self.use_token()
            from selenium.webdriver.support.ui import Select
            Select(self.driver.find_element('id', 'body-select')).select_by_value('jupiter')
            self.driver.find_element('id', 'track-body').click()
            self.wait_text('ack-track-body', lambda t: 'by lmt-ephemeris' in t and
                           ('ACCEPTED' in t or ('REJECTED' in t and 'upiter' in t)), 20)
            if 'ACCEPTED' in self.text('ack-track-body'):
                lmtctl('--timeout', '30', 'stop', timeout=40)
        finally:
            self.shot('body')

    def test_4_estop_and_reset(self):
        try:
            self.use_token()
            self.driver.find_element('id', 'estop').click()
            self.wait_text('estop-state', lambda t: t == 'ESTOP', 10)
            self.assertTrue(lmtctl_status()['estop'])
            self.shot('estop')
            # the plant's estop event, in the page's log and in /api/events as lmtctl prints it
            self.wait_text('events', lambda t: 'estop: emergency stop' in t, 10)
            events = [e for e in http('GET', '/api/events')[1]['events'] if e['code'] == 'estop']
            self.assertTrue(events)
            self.assertIn(json.dumps(events[-1], separators=(',', ':'), ensure_ascii=False),
                          lmtctl('--json', 'events').stdout.splitlines())
            # The alarm list: the plant's estop, flashing until muted here, then acknowledged by
            # alice from the page; the reset's re-arm clears it and it leaves the list.
            # The table is drawn again whenever the list changes: each read and click is one
            # script on the row as it is then (a row held across a redraw would be stale).
            row = '#alarms tr[data-key="lmt-plant estop"]'
            js = self.driver.execute_script
            cls = lambda: js('const r = document.querySelector(arguments[0]); return r ? r.className : ""', row)  # noqa: E731
            txt = lambda: js('const r = document.querySelector(arguments[0]); return r ? r.textContent : ""', row)  # noqa: E731
            click = lambda b: js('const e = document.querySelector(arguments[0]); if (e) e.click(); return !!e',  # noqa: E731
                                 row + ' button.' + b)
            find = lambda: cls() != ''  # noqa: E731
            wait_for('the alarm row', lambda: 'unacked' in cls(), 10)
            self.assertIn('ACTIVE', cls())
            self.wait_text('alarm-count', lambda t: 'not acknowledged' in t and not t.startswith('0 active'), 5)
            self.assertTrue(click('alarm-mute'))
            wait_for('muted', lambda: 'muted' in cls(), 5)
            self.assertTrue(click('alarm-ack'))
            wait_for('acknowledged by alice', lambda: 'by alice' in txt(), 10)
            self.assertIn('ack_alarm', self.text('ack-alarm'))
            self.assertIn('COMPLETE', self.text('ack-alarm'))
            self.shot('alarm')
            self.driver.find_element('id', 'reset').click()
            self.wait_text('estop-state', lambda t: t == 'clear', 10)
            self.assertFalse(lmtctl_status()['estop'])
            self.assertIn('COMPLETE', self.text('ack-basic'))
            wait_for('the alarm gone', lambda: not find(), 10)
        finally:
            self.shot('reset')

    def test_4a_the_mount_selector_shows_each_mount(self):
        """With two mounts on the domain the header has a selector; every view follows the mount
        selected (its status, its alarms, its events), and commands go to it."""
        from selenium.webdriver.support.ui import Select
        try:
            box = self.driver.find_element('id', 'mount-box')
            wait_for('the selector', box.is_displayed, 10)
            sel = Select(self.driver.find_element('id', 'mount'))
            self.assertEqual([o.text for o in sel.options], ['lmt1', 'lmt2'])
            lmt1 = http('GET', '/api/status?mount=lmt1')[1]
            if lmt1['estop'] or lmt1['mode'] == 'FAULT':  # what a failed case before may have left
                command('reset')
            if lmt1['mode'] not in ('TRACKING', 'SLEWING'):
                self.assertEqual(command('track', {'star': 'Regulus'})[0], 200)
            self.wait_text('target', lambda t: t == 'Regulus', 20)
            sel.select_by_value('lmt2')
            self.wait_text('target', lambda t: t == '–', 10)  # lmt2 tracks nothing
            lmt2 = http('GET', '/api/status?mount=lmt2')[1]
            self.assertEqual(lmt2['target'], '')
            self.wait_text('mode', lambda t: t == lmt2['mode'], 10)
            self.shot('mount_lmt2')
            # A command from the page goes to the mount selected: a stop of lmt2 leaves lmt1 tracking.
            self.use_token()
            self.driver.find_element('id', 'stop').click()
            self.wait_text('ack-basic', lambda t: 'COMPLETE' in t or 'refused' in t, 10)
            self.assertEqual(http('GET', '/api/status?mount=lmt1')[1]['target'], 'Regulus')
            sel.select_by_value('lmt1')
            self.wait_text('target', lambda t: t == 'Regulus', 10)
            # Only the answer the page was meant to get refused (the browser logs its 422).
            self.assertEqual([e for e in self.severe_console()
                              if not (e.get('source') == 'network' and '/api/commands' in e['message'] and
                                      'status of 422' in e['message'])], [])
        finally:
            self.shot('mount_lmt1')

    def test_5_read_only_has_no_working_controls(self):
        d = self.driver  # the same browser (a browser's start-up is the slowest step on a loaded machine)
        d.get_log('browser')  # drop what the operator's page logged
        d.get(f'http://127.0.0.1:{ARGS.port + 1}/')  # another origin: no token in its storage
        try:
            wait_for('read-only banner', lambda: 'read-only' in d.find_element('id', 'access').text, 10)
            wait_for('status shown', lambda: d.find_element('id', 'mode').text != '–', 10)
            before = fingerprint(lmtctl_status())
            ids = d.execute_script('return Array.from(document.querySelectorAll('
                                   '"#controls button, #controls input, #controls select")).map(e => e.id)')
            self.assertGreater(len(ids), 10)
            for i in ids:
                self.assertFalse(d.find_element('id', i).is_enabled(), i)
            self.assertFalse(d.find_element('id', 'token-box').is_displayed())
            d.execute_script('document.getElementById("estop").click(); document.getElementById("park").click()')
            time.sleep(1.0)
            self.assertEqual(fingerprint(lmtctl_status()), before)
            self.assertEqual(self.severe_console(), [])
        finally:
            self.shot('read_only')


def main():
    global ARGS
    p = argparse.ArgumentParser()
    p.add_argument('--bin', required=True)
    p.add_argument('--out', required=True)
    p.add_argument('--domain', type=int, default=60)
    p.add_argument('--port', type=int, default=18000)
    p.add_argument('--budget', type=int, default=420, help='seconds for the whole run (then tear down, fail)')
    p.add_argument('--api-only', action='store_true', help='the API cases only (no browser)')
    ARGS, rest = p.parse_known_args()
    ARGS.bin = os.path.abspath(ARGS.bin)
    ARGS.out = os.path.abspath(ARGS.out)
    suite = unittest.TestSuite()
    loader = unittest.TestLoader()
    suite.addTests(loader.loadTestsFromTestCase(Api))
    if not ARGS.api_only:
        suite.addTests(loader.loadTestsFromTestCase(Browser))
    # Not setUpModule: tear_down must run also when set_up fails half-way, on SIGTERM, and when
    # the run takes longer than --budget (before ctest's TIMEOUT, whose SIGKILL would leave the
    # stack running).
    # unittest records any other exception as one case's error and goes on; KeyboardInterrupt
    # ends the run.
    def stop_run(signum, _):
        print(f'test_web_console: {signal.Signals(signum).name}'
              f'{f" (over the budget of {ARGS.budget} s)" if signum == signal.SIGALRM else ""}; stopping everything',
              file=sys.stderr, flush=True)
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, stop_run)
    signal.signal(signal.SIGALRM, stop_run)
    signal.alarm(ARGS.budget)
    class Result(unittest.TextTestResult):
        def addError(self, test, err):
            super().addError(test, err)
            self.stream.writeln(self._exc_info_to_string(err, test))

        def addFailure(self, test, err):
            super().addFailure(test, err)
            self.stream.writeln(self._exc_info_to_string(err, test))
    r = None
    try:
        set_up()
        r = unittest.TextTestRunner(verbosity=2, resultclass=Result).run(suite)
    except KeyboardInterrupt:
        r = None
    finally:
        signal.alarm(0)
        tear_down()
    sys.exit(0 if r is not None and r.wasSuccessful() else 1)


if __name__ == '__main__':
    main()
