"""The dashboard's task list and cancel control in headless Chromium (issue 25): the paper's task injected from the
page, its row (state, each sub-task's state and holder, holders' costs, times), the filters, sub-task 1 cancelled
with the two-click control (robot1 drops it), then the whole task; a queued task's sub-task cancelled from its row
(allocated without it).  Skips like test_dashboard_browser.py where
chromium, chromedriver or selenium is missing; robots are `taskupdate robot` processes over DDS on loopback."""

from __future__ import annotations

from helpers import dashboard_util as du
from helpers.dashboard_util import PAPER, dashboard, open_live, paper_robots, type_formulas, wait_for

pytestmark, env, driver = du.browser_module()

from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import Select  # noqa: E402

TASKS_JS = """return [...document.querySelectorAll('#tasks tbody tr[data-task]')].map(tr => [
  tr.getAttribute('data-task'), {
  state: tr.getAttribute('data-state'), hidden: tr.hidden, cells: [...tr.children].map(c => c.textContent),
  subs: [...tr.querySelectorAll('.sub')].map(s => [s.querySelector('.sub-state').textContent, s.textContent]),
  buttons: [...tr.querySelectorAll('button')].map(b => b.className)}]);"""


def tasks(driver) -> dict[str, dict]:
    return dict(driver.execute_script(TASKS_JS))


def robot_assigned(driver, rid: str) -> str:
    return driver.execute_script("const tr = document.querySelector(`#robots tr[data-robot='${arguments[0]}']`);"
                                 "return tr ? tr.children[5].textContent : null;", rid)


def click_twice(driver, css: str, what: str) -> None:
    """The cancel control: the first click arms it ("confirm cancel"), the second sends."""
    wait_for(driver, lambda d: d.find_element(By.CSS_SELECTOR, css).click() is None, 30, what)
    wait_for(driver, lambda d: d.find_element(By.CSS_SELECTOR, css).text == "confirm cancel", 10, f"{what} armed")
    wait_for(driver, lambda d: d.find_element(By.CSS_SELECTOR, css).click() is None, 10, f"{what} confirmed")


def test_task_list_filters_and_cancel_control(env, tmp_path, driver):
    # steps of 3 s: robot1 would pull the lever (sub-task 1) three steps after the allocation; the click comes first
    with paper_robots(env, tmp_path, 3.0) as sc, \
            dashboard([str(PAPER), "--transport", "dds", "--lost-after", "15"], env) as url:
        open_live(driver, url)
        du.wait_robots_waiting(driver, 3)
        type_formulas(driver, sc.new_task.subtasks).click()
        # the id and the state from one read of the list (read twice, the task could go allocated -> executing)
        tid, _ = wait_for(driver, lambda d: next(((t, r) for t, r in tasks(d).items()
                                                  if r["state"] in ("allocated", "executing")), None), 120,
                          "the task allocated in the task list")
        # the task is executing from its first holder's heartbeat on; each sub-task from its own holder's (robot2's
        # comes up to a 3 s step later: reading the row at the first one was this test's flake)
        row = wait_for(driver, lambda d: (r := tasks(d)[tid])["state"] == "executing"
                       and [s[0] for s in r["subs"]] == ["executing"] * 3 and r, 60, "every sub-task executing")
        assert [s[1].split(" ")[2] for s in row["subs"]] == ["robot1", "robot1", "robot2"]  # "j: state holder"
        assert "F(room3 & pull_lever)" in row["subs"][1][1]
        assert row["cells"][3].startswith("robot1 [0, 1]: ") and "robot2 [2]: " in row["cells"][3]
        assert row["cells"][4] != "-" and row["cells"][5] != "-"  # injected, allocated
        assert row["buttons"].count("cancel-subtask") == 3 and "cancel-task" in row["buttons"]
        # filters: by state and by text (task, robot or formula)
        state = Select(driver.find_element(By.ID, "task-state"))
        state.select_by_value("cancelled")
        assert tasks(driver)[tid]["hidden"]
        state.select_by_value("open")
        assert not tasks(driver)[tid]["hidden"]
        state.select_by_value("")
        text = driver.find_element(By.ID, "task-text")
        text.send_keys("no such formula")
        assert tasks(driver)[tid]["hidden"]
        text.clear()
        text.send_keys("pull_lever")
        assert not tasks(driver)[tid]["hidden"]
        text.clear()
        driver.execute_script("document.getElementById('task-text').dispatchEvent(new Event('input'))")
        # cancel sub-task 1: robot1 drops it, robot2 keeps its sub-task
        click_twice(driver, f'#tasks tr[data-task="{tid}"] .cancel-subtask[data-index="1"]', "sub-task 1's cancel")
        status = wait_for(driver, lambda d: d.find_element(By.ID, "cancel-status").text, 30, "the cancel sent")
        assert f"cancel of {tid} sub-task 1 sent" in status
        wait_for(driver, lambda d: tasks(d)[tid]["subs"][1][0] == "cancelled", 60, "sub-task 1 cancelled")
        row = tasks(driver)[tid]
        assert row["subs"][0][0] != "cancelled" and row["subs"][2][0] != "cancelled"
        assert row["state"] != "cancelled" and row["cells"][3].startswith("robot1 [0]: ")
        wait_for(driver, lambda d: robot_assigned(d, "robot1").startswith("0: ") and
                 "pull_lever" not in robot_assigned(d, "robot1"), 30, "robot1's row without sub-task 1")
        assert "task_cancelled" in driver.execute_script(
            "return [...document.querySelectorAll('#events .ev-kind')].map(e => e.textContent)")
        # then the whole task: its row says cancelled and offers no cancel any more
        click_twice(driver, f'#tasks tr[data-task="{tid}"] .cancel-task', "the task's cancel")
        wait_for(driver, lambda d: tasks(d)[tid]["state"] == "cancelled", 60, "the task cancelled")
        wait_for(driver, lambda d: tasks(d)[tid]["buttons"] == [], 10, "no cancel control on a cancelled task")
        assert {s[0] for s in tasks(driver)[tid]["subs"]} == {"cancelled"}


def test_a_queued_tasks_sub_task_is_cancelled_from_the_page(env, tmp_path, driver):
    """Robots with ``--startup-grace 40`` start no token for 40 s (the log admits at once): the second of two tasks
    waits queued, and its row offers a cancel per sub-task.  Sub-task 1 cancelled from the page (the dashboard signs
    as ``operator``, who injected it) shows cancelled while the task is still queued, and the task is then allocated
    without it."""
    import re
    import time

    from taskupdate_ros.cli.demo_cmd import start_robots, stop_processes
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.injector import Injector
    from taskupdate_ros.security import load_security
    from taskupdate_ros.transport.dds import DdsTransport

    sc = load_scenario(PAPER)
    procs = start_robots(str(PAPER), sc.robot_ids, env, tmp_path, 0.2, "token", wait_at_step=sc.new_task.after_steps,
                         extra=["--startup-grace", "40"])
    t = DdsTransport("test_dashboard_queued", domain_id=int(env["ROS_DOMAIN_ID"]))
    try:
        inj = Injector(t, sender="operator", security=load_security(member="operator"))
        with dashboard([str(PAPER), "--transport", "dds"], env) as url:
            open_live(driver, url)
            end = time.monotonic() + 60
            while not (inj.sequencer and len(inj.robots) == 3):
                assert time.monotonic() < end, "three robots and the log's leader"
                t.spin(timeout=0.1)
            started = time.monotonic()
            inj.publish(list(sc.new_task.subtasks), task_id="first")
            inj.publish(["F(room4 & drop_off)", "F(room5 & scan)", "F(room2 & scan)"], task_id="queued")
            row = wait_for(driver, lambda d: (r := tasks(d).get("queued")) is not None and r["state"] == "queued"
                           and r["buttons"].count("cancel-subtask") == 3 and r, 30, "the queued task's row")
            assert [s[0] for s in row["subs"]] == ["pending"] * 3
            click_twice(driver, '#tasks tr[data-task="queued"] .cancel-subtask[data-index="1"]', "sub-task 1's cancel")
            wait_for(driver, lambda d: tasks(d)["queued"]["subs"][1][0] == "cancelled", 30, "sub-task 1 cancelled")
            row = tasks(driver)["queued"]
            assert row["state"] == "queued" and [s[0] for s in row["subs"]] == ["pending", "cancelled", "pending"], row
            assert time.monotonic() - started < 40, "the cancel came after the grace: the task was not queued"
            row = wait_for(driver, lambda d: (r := tasks(d)["queued"])["state"] in ("allocated", "executing", "done")
                           and r, 120, "the queued task allocated")
            assert row["subs"][1][0] == "cancelled" and "cancelled" not in (row["subs"][0][0], row["subs"][2][0])
            held = [j.strip() for js in re.findall(r"\[([\d, ]*)\]", row["cells"][3]) for j in js.split(",")]
            assert "1" not in held and {"0", "2"} <= set(held), row["cells"][3]  # holders: robot [j, ...]: cost
    finally:
        t.shutdown()
        stop_processes(procs)
